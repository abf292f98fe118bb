"""Fakes for the outside world (an Ollama server), used by the tests."""
