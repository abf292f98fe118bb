# reachgate lab server: Mosquitto, Ollama and the six server services.
#
#   cp deploy/.env.example deploy/.env        # then set the passwords in deploy/.env
#   mosquitto_passwd -c mosquitto/passwd reachgate-sync     # one account per service and robot,
#                                                           # same passwords (mosquitto/README.md)
#   mosquitto/certs/{ca.crt,server.crt,server.key}          # the TLS listener's certificate
#   docker compose -f deploy/compose.yaml up -d --build
#   docker compose -f deploy/compose.yaml exec ollama ollama pull qwen2.5vl:7b   # once
#   docker compose -f deploy/compose.yaml exec ollama ollama pull qwen3:8b       # once
#
# Robots run `reachgate agent --robot <id>` on board and connect over TLS to port 8883
# (`REACHGATE_BROKER_URL=mqtts://<server>:8883`, `REACHGATE_MQTT_CA_FILE=ca.crt`) with their
# own account. The plain listener (1883) serves the compose network only.
# For a lab without robots, the "sim-robots" profile runs simulated agents:
#
#   docker compose -f deploy/compose.yaml --profile sim-robots up -d
name: reachgate

x-reachgate-image: &reachgate-image
  image: reachgate:${REACHGATE_IMAGE_TAG:-dev}
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  restart: unless-stopped
  init: true
  volumes:
    - ../config:/etc/reachgate:ro

# Each service logs in with its own account (least authority, mosquitto/acl).
x-server-env: &server-env
  REACHGATE_BROKER_URL: mqtt://mosquitto:1883
  REACHGATE_CONFIG: /etc/reachgate/reachgate.yaml
  REACHGATE_LOG_LEVEL: ${REACHGATE_LOG_LEVEL:-INFO}

x-needs-broker: &needs-broker
  mosquitto:
    condition: service_started

services:
  mosquitto:
    image: eclipse-mosquitto:2
    restart: unless-stopped
    # Only the TLS listener leaves the host; 1883 stays on the compose network.
    ports:
      - "8883:8883"
    volumes:
      - ../mosquitto/production.conf:/mosquitto/config/mosquitto.conf:ro
      - ../mosquitto/certs:/mosquitto/config/certs:ro
      - ../mosquitto/passwd:/mosquitto/config/passwd:ro
      - ../mosquitto/acl:/mosquitto/config/acl:ro
      - mosquitto-data:/mosquitto/data

  # Models are never downloaded by reachgate. Pull them once, as an operator:
  #   docker compose -f deploy/compose.yaml exec ollama ollama pull qwen2.5vl:7b
  #   docker compose -f deploy/compose.yaml exec ollama ollama pull qwen3:8b
  # Until then the scene and reasoner services report model_not_found and hold.
  ollama:
    image: ollama/ollama
    restart: unless-stopped
    environment:
      # Keep both models resident: a cold load takes seconds, far past the 2 s timeout.
      OLLAMA_KEEP_ALIVE: 30m
      OLLAMA_MAX_LOADED_MODELS: "2"
      OLLAMA_NUM_PARALLEL: "1"
    volumes:
      - ollama-models:/root/.ollama
    # Not published: only the scene and reasoner services talk to it. For debugging,
    # add `ports: ["127.0.0.1:11434:11434"]`.
    healthcheck:
      test: ["CMD", "ollama", "list"]
      interval: 10s
      timeout: 5s
      retries: 12
      start_period: 10s
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: all
              capabilities: [gpu]

  sync:
    <<: *reachgate-image
    command: ["reachgate", "serve", "sync"]
    environment:
      <<: *server-env
      REACHGATE_MQTT_USERNAME: reachgate-sync
      REACHGATE_MQTT_PASSWORD: ${REACHGATE_SYNC_PASSWORD:?set REACHGATE_SYNC_PASSWORD in deploy/.env}
    depends_on:
      <<: *needs-broker

  scene:
    <<: *reachgate-image
    command: ["reachgate", "serve", "scene"]
    environment:
      <<: *server-env
      REACHGATE_MQTT_USERNAME: reachgate-scene
      REACHGATE_MQTT_PASSWORD: ${REACHGATE_SCENE_PASSWORD:?set REACHGATE_SCENE_PASSWORD in deploy/.env}
      REACHGATE_SCENE__BACKEND: ${REACHGATE_SCENE_BACKEND:-ollama}
      REACHGATE_SCENE__OLLAMA_HOST: http://ollama:11434
    depends_on:
      <<: *needs-broker
      ollama:
        condition: service_healthy

  geometry:
    <<: *reachgate-image
    command: ["reachgate", "serve", "geometry"]
    environment:
      <<: *server-env
      REACHGATE_MQTT_USERNAME: reachgate-geometry
      REACHGATE_MQTT_PASSWORD: ${REACHGATE_GEOMETRY_PASSWORD:?set REACHGATE_GEOMETRY_PASSWORD in deploy/.env}
    depends_on:
      <<: *needs-broker

  reasoner:
    <<: *reachgate-image
    command: ["reachgate", "serve", "reasoner"]
    environment:
      <<: *server-env
      REACHGATE_MQTT_USERNAME: reachgate-reasoner
      REACHGATE_MQTT_PASSWORD: ${REACHGATE_REASONER_PASSWORD:?set REACHGATE_REASONER_PASSWORD in deploy/.env}
      REACHGATE_REASONER__BACKEND: ${REACHGATE_REASONER_BACKEND:-ollama}
      REACHGATE_REASONER__OLLAMA_HOST: http://ollama:11434
    depends_on:
      <<: *needs-broker
      ollama:
        condition: service_healthy

  reach:
    <<: *reachgate-image
    command: ["reachgate", "serve", "reach"]
    environment:
      <<: *server-env
      REACHGATE_MQTT_USERNAME: reachgate-reach
      REACHGATE_MQTT_PASSWORD: ${REACHGATE_REACH_PASSWORD:?set REACHGATE_REACH_PASSWORD in deploy/.env}
    depends_on:
      <<: *needs-broker

  command:
    <<: *reachgate-image
    command: ["reachgate", "serve", "command"]
    environment:
      <<: *server-env
      REACHGATE_MQTT_USERNAME: reachgate-command
      REACHGATE_MQTT_PASSWORD: ${REACHGATE_COMMAND_PASSWORD:?set REACHGATE_COMMAND_PASSWORD in deploy/.env}
    depends_on:
      <<: *needs-broker

  # Simulated robots (profile sim-robots): each logs in with its own robot account, so the
  # broker ACL applies to them exactly as to the real robots.
  agent-go2:
    <<: *reachgate-image
    profiles: ["sim-robots"]
    command: ["reachgate", "agent", "--robot", "go2", "--sim"]
    environment:
      REACHGATE_BROKER_URL: mqtt://mosquitto:1883
      REACHGATE_MQTT_USERNAME: go2
      REACHGATE_MQTT_PASSWORD: ${REACHGATE_GO2_PASSWORD:?set REACHGATE_GO2_PASSWORD in deploy/.env}
      REACHGATE_CONFIG: /etc/reachgate/reachgate.yaml
      REACHGATE_LOG_LEVEL: ${REACHGATE_LOG_LEVEL:-INFO}
    depends_on:
      <<: *needs-broker

  agent-svea:
    <<: *reachgate-image
    profiles: ["sim-robots"]
    command: ["reachgate", "agent", "--robot", "svea", "--sim"]
    environment:
      REACHGATE_BROKER_URL: mqtt://mosquitto:1883
      REACHGATE_MQTT_USERNAME: svea
      REACHGATE_MQTT_PASSWORD: ${REACHGATE_SVEA_PASSWORD:?set REACHGATE_SVEA_PASSWORD in deploy/.env}
      REACHGATE_CONFIG: /etc/reachgate/reachgate.yaml
      REACHGATE_LOG_LEVEL: ${REACHGATE_LOG_LEVEL:-INFO}
    depends_on:
      <<: *needs-broker

volumes:
  mosquitto-data:
  ollama-models:
