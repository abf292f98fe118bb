"""`reachgate` command line.

    reachgate up        Mosquitto + every service + both agents, as separate processes (live view)
    reachgate status    what a running stack is doing (--broker URL; --once, --json)
    reachgate run       every service and simulated agents in one process (in-memory bus)
    reachgate sim       a paper scenario in simulated time, with report and figures
    reachgate serve X   one service (sync|scene|geometry|reasoner|reach|command) over MQTT
    reachgate agent     a robot agent (paho-mqtt): its team-file adapter (ros2), or --sim
    reachgate replay    a rosbag2 through the gates in simulated time (--map TOPICS.yaml)
    reachgate tube      print one candidate's reachable tube as JSON
    reachgate bench     benchmarks: `bench reach`, `bench geometry`, `bench load`
    reachgate schemas   check or rewrite the committed JSON Schemas
    reachgate keys      make the Ed25519 key pair that signs commands

Bad arguments exit with status 2 and a message naming the argument.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from shared.stack import SERVICES


def _settings(args: argparse.Namespace):
    from pydantic import ValidationError

    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from services.settings import load_settings

    overrides = {}
    if getattr(args, "broker", None):
        overrides["broker_url"] = args.broker
    try:
        return load_settings(getattr(args, "config", None), **overrides)
    except (ValidationError, ValueError, FileNotFoundError) as exc:
        print(f"reachgate: invalid configuration:\n{exc}", file=sys.stderr)
        raise SystemExit(2) from exc


def cmd_serve(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(prog="reachgate serve", description="Run one service over MQTT.")
    p.add_argument("service", choices=SERVICES)
    p.add_argument("--config", help="YAML settings file (else REACHGATE_CONFIG)")
    p.add_argument("--broker", help="mqtt://HOST:PORT (else REACHGATE_BROKER_URL)")
    p.add_argument("--instance", default=None,
                   help="instance id (client id reachgate-<service>-<instance>, health topic); "
                        "default <host>-<pid>, unique per process")
    args = p.parse_args(argv)
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.process import default_instance, serve_service
    from shared.signing import SigningError

    instance = args.instance if args.instance is not None else default_instance()
    if not instance or any(c in instance for c in "/+#") or len(instance) > 64:
        p.error(f"--instance: expected 1-64 characters without '/', '+' or '#', got {instance!r}")
    try:
        return serve_service(args.service, _settings(args), instance=instance)
    except SigningError as exc:
        print(f"reachgate: invalid configuration: {exc}", file=sys.stderr)
        return 2


def cmd_agent(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(prog="reachgate agent", description="Run a robot agent (paho-mqtt).")
    p.add_argument("--robot", required=True, help="robot id from the settings (e.g. go2, svea)")
    p.add_argument("--config")
    p.add_argument("--broker")
    p.add_argument("--sim", action="store_true", help="drive a simulated robot instead of hardware")
    p.add_argument("--scenario", default="S1", help="scenario the simulated robot lives in (with --sim)")
    args = p.parse_args(argv)
    settings = _settings(args)
    if args.robot not in settings.robots:
        p.error(f"--robot: expected one of {', '.join(settings.robots)}, got {args.robot!r}")
    if not args.sim:
        kind = settings.robots[args.robot].adapter.kind
        if kind == "ros2":
            # lazy-import: CLI start-up (a subcommand loads only its own code)
            from services.agent.ros2.agent import serve_ros2_agent

            try:
                return serve_ros2_agent(args.robot, settings)
            except ValueError as exc:
                p.error(str(exc))
        p.error(f"--robot: robots.{args.robot}.adapter is {kind!r}: a ros2 adapter runs here (team file, "
                "docs/integrators.md), an external robot speaks MQTT itself, a simulated one needs --sim")
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.process import serve_agent
    from shared.signing import SigningError

    try:
        return serve_agent(args.robot, settings, scenario=args.scenario)
    except SigningError as exc:
        print(f"reachgate: invalid configuration: {exc}", file=sys.stderr)
        return 2


def cmd_up(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(prog="reachgate up",
                                description="Start Mosquitto, every service and both agents as processes.")
    p.add_argument("--broker", help="use this broker instead of starting Mosquitto")
    p.add_argument("--config")
    p.add_argument("--log-dir", default="runs/up", help="where each process writes its log")
    p.add_argument("--scenario", default="S1", help="scenario of the simulated robots")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--scene-workers", type=int, default=1,
                   help="scene worker processes sharing the frames ($share subscription)")
    p.add_argument("--no-view", action="store_true",
                   help="no live status view (default: shown when stdout is a terminal)")
    args = p.parse_args(argv)
    if args.duration is not None and args.duration <= 0:
        p.error(f"--duration: expected a positive number of seconds, got {args.duration}")
    if not 1 <= args.scene_workers <= 16:
        p.error(f"--scene-workers: expected a whole number from 1 to 16, got {args.scene_workers}")
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.process import up

    return up(broker=args.broker, config=args.config, log_dir=args.log_dir, scenario=args.scenario,
              duration=args.duration, view=sys.stdout.isatty() and not args.no_view,
              scene_workers=args.scene_workers)


def cmd_status(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(
        prog="reachgate status",
        description="What a running stack is doing, read from its health, decision and command topics: "
                    "per robot the last decision, its reason, the command in force and its age, decisions/s; "
                    "per service its health and counters; the broker's state.")
    p.add_argument("--broker", help="mqtt://HOST:PORT (else REACHGATE_BROKER_URL / the settings)")
    p.add_argument("--config", help="YAML settings file (for the broker URL and credentials)")
    p.add_argument("--once", action="store_true", help="listen for --window seconds, print the view once, exit")
    p.add_argument("--json", action="store_true", help="like --once, printing the snapshot as JSON")
    p.add_argument("--window", type=float, default=3.0, help="seconds to listen with --once/--json (default 3)")
    args = p.parse_args(argv)
    if not args.window > 0:
        p.error(f"--window: expected a positive number of seconds, got {args.window}")
    settings = _settings(args)
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.bus.mqtt import BrokerTls
    from shared.logs import configure_logging
    from shared.status import status_main

    configure_logging("warning")
    # The robots and services the settings name are shown even when silent ("unseen").
    return status_main(broker_url=settings.broker_url, username=settings.mqtt_username,
                       password=settings.mqtt_password.get_secret_value() if settings.mqtt_password else None,
                       tls=BrokerTls.configured(settings.mqtt_ca_file, settings.mqtt_cert_file, settings.mqtt_key_file),
                       once=args.once, as_json=args.json, window_s=args.window,
                       robots=tuple(settings.robots), services=SERVICES)


def cmd_run(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(prog="reachgate run",
                                description="All services and simulated agents in one process (in-memory bus).")
    p.add_argument("--scenario", default="S3")
    p.add_argument("--duration", type=float, default=5.0, help="simulated seconds")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--config")
    p.add_argument("--verbose", action="store_true", help="show the services' log lines (default: errors only)")
    args = p.parse_args(argv)
    if args.duration <= 0:
        p.error(f"--duration: expected a positive number of seconds, got {args.duration}")
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.logs import configure_logging
    from shared.sim.runner import run_main

    configure_logging("info" if args.verbose else "error")

    return run_main(args)


def cmd_sim(argv: Sequence[str]) -> int:
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.sim.runner import sim_main

    return sim_main(list(argv))


def cmd_replay(argv: Sequence[str]) -> int:
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.replay import replay_main

    return replay_main(list(argv))


def cmd_tube(argv: Sequence[str]) -> int:
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.reach.cli import tube_main

    return tube_main(list(argv))


def cmd_bench(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(prog="reachgate bench", description="Benchmarks that print numbers.")
    p.add_argument("what", choices=("reach", "geometry", "load"))
    args, rest = p.parse_known_args(argv)
    if args.what == "load":
        # lazy-import: CLI start-up (a subcommand loads only its own code)
        from shared.loadbench import bench_main as load_bench

        return load_bench(rest)
    if args.what == "reach":
        # lazy-import: CLI start-up (a subcommand loads only its own code)
        from services.reach.bench import bench_main

        return bench_main(rest)
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.geometry.bench import bench_main as geometry_bench

    return geometry_bench(rest)


def cmd_schemas(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(prog="reachgate schemas", description="Committed JSON Schemas of the contracts.")
    p.add_argument("--write", action="store_true", help="rewrite contracts/schemas/")
    args = p.parse_args(argv)
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from contracts.export import drifted, write_schemas

    if args.write:
        for path in write_schemas():
            print(path)
        return 0
    bad = drifted()
    if bad:
        print("schemas drifted from the models (run `reachgate schemas --write`): " + ", ".join(bad))
        return 1
    print("schemas up to date")
    return 0


def cmd_keys(argv: Sequence[str]) -> int:
    p = argparse.ArgumentParser(
        prog="reachgate keys",
        description="Write an Ed25519 key pair for command signatures: NAME.key (private, for "
                    "command.signing_key_file on the server) and NAME.pub (for each robot's "
                    "command_public_keys).")
    p.add_argument("--out", required=True, help="folder to write the two files into")
    p.add_argument("--name", default="command", help="file name stem (default: command)")
    args = p.parse_args(argv)
    # lazy-import: CLI start-up (a subcommand loads only its own code)
    from shared.signing import generate_keypair

    for path in generate_keypair(args.out, args.name):
        print(path)
    return 0


SUBCOMMANDS: dict[str, Callable[[Sequence[str]], int]] = {
    "agent": cmd_agent,
    "bench": cmd_bench,
    "keys": cmd_keys,
    "replay": cmd_replay,
    "run": cmd_run,
    "schemas": cmd_schemas,
    "serve": cmd_serve,
    "sim": cmd_sim,
    "status": cmd_status,
    "tube": cmd_tube,
    "up": cmd_up,
}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    cmd = SUBCOMMANDS.get(argv[0])
    if cmd is None:
        print(f"reachgate: unknown command {argv[0]!r}; expected one of {', '.join(SUBCOMMANDS)}", file=sys.stderr)
        return 2
    try:
        return cmd(argv[1:])
    except ModuleNotFoundError as exc:
        # lazy-import: CLI start-up (a subcommand loads only its own code)
        from shared.extras import missing_extra_message

        message = missing_extra_message(exc)
        if message is None:
            raise
        print(message, file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
