# The fake Ollama server fixture. Redundant (harmless) once tests/conftest.py imports it too.
from tests.fakes.ollama_server import fake_ollama  # noqa: F401
