"""``twin live`` (follow a running cell over OPC UA or MQTT) and ``twin plant serve`` (a virtual
plant serving a cell's line), docs/live.md."""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path

from twin.cli.args import config_arg, integer, number, seed_arg

__all__ = ["add"]


def _setup(args):
    """(config, mapping) of the command's cell."""
    from twin.cli.args import args_config
    from twin.config import motion_params
    from twin.live.mapping import load_mapping, mapping_path

    overrides = {"safety": {"mode": args.safety}} if getattr(args, "safety", None) else None
    cfg = args_config(args, overrides, {"safety.mode": "--safety"})
    mp = motion_params(cfg)
    path = Path(args.mapping) if args.mapping else mapping_path(cfg.cell)
    return cfg, load_mapping(path, (mp.cell_sf_min, mp.cell_sf_max))


def _backend(args, cfg):
    """The robot backend of the twin's line model (the calibrated one unless ``--backend`` says)."""
    from twin.cli.args import progress_message
    from twin.robot.backends import cycle_table, make_backend

    table = cycle_table(cfg, None, progress=progress_message)
    backend = make_backend(getattr(args, "backend", "calibrated"), cfg, None, table=table, progress=progress_message)
    backend.twin_cycle_table = table
    return backend


def _transport(args, mapping) -> str:
    t = args.transport or ("opcua" if mapping.opcua is not None else "mqtt")
    from twin.errors import TwinError

    if t == "opcua" and mapping.opcua is None or t == "mqtt" and mapping.mqtt is None:
        raise TwinError(f"--transport {t}: {mapping.path} has no [{t}] table")
    return t


def _mqtt_host(args, mapping):
    if not args.broker:
        return mapping.mqtt.host, mapping.mqtt.port
    host, _, port = args.broker.rpartition(":")
    from twin.errors import TwinError

    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise TwinError(f"--broker {args.broker!r} must be HOST:PORT")
    return host, int(port)


def _cmd_live(args: argparse.Namespace) -> int:
    from twin.errors import TwinError
    from twin.live import mqtt as lmqtt
    from twin.live import opcua as lopcua
    from twin.live.credentials import load_credentials
    from twin.live.plantlog import PlantLog, WriteLog
    from twin.live.session import run_live
    from twin.live.shadow import Shadow
    from twin.live.writeback import Governor
    from twin.io import output_file

    cfg, mapping = _setup(args)
    transport = _transport(args, mapping)
    creds = load_credentials(args.credentials)
    security = (lopcua if transport == "opcua" else lmqtt).check_security(mapping, creds, args.insecure)
    if args.write and not mapping.write.enabled:
        raise TwinError(f"--write: {mapping.path} has [write] enabled = false; the SF is written only where the "
                        "mapping enables it")
    log_path = output_file(args.log, "--log", args.force, (".csv",)) if args.log else None
    writes_path = output_file(args.write_log, "--write-log", args.force, (".csv",)) if args.write_log else None

    backend = None if args.check else _backend(args, cfg)

    async def main() -> int:
        queue: asyncio.Queue = asyncio.Queue()
        if transport == "opcua":
            link = lopcua.OpcuaClient(mapping, queue, creds, args.insecure, notice=_notice,
                                      timeout_s=args.connect_timeout, endpoint=args.endpoint,
                                      security=security)
            if args.check:
                lines = await link.check()
                for line in lines:
                    print(line)
                print(f"{len(lines)} problem(s) in {mapping.path} against {link.endpoint}" if lines
                      else f"all {len(mapping.opcua.nodes)} nodes of {mapping.path} are there, of the right types")
                return 1 if lines else 0
        else:
            host, port = _mqtt_host(args, mapping)
            link = lmqtt.MqttClient(mapping, queue, asyncio.get_running_loop(), creds, notice=_notice,
                                    timeout_s=args.connect_timeout, host=host, port=port)
            link.start()
            if args.check:
                wait = args.duration or 10.0
                link.notice = lambda line: None  # the lines below say it once
                lines = await link.check(wait)
                link.stop()
                for line in lines:
                    print(line)
                n = len(mapping.mqtt.signals)
                print(f"{len(lines)} problem(s) in {mapping.path} on the broker at {host}:{port} (listened {wait:g} s)"
                      if lines else f"all {n} topics of {mapping.path} sent well-formed payloads within {wait:g} s")
                return 1 if lines else 0
        plant_log = PlantLog(log_path) if log_path else None
        shadow = Shadow(cfg.line.buffer_capacity, robot_ref=backend.expected_cycle_time,
                        on_cycle=plant_log.cycle if plant_log else None)
        governor = Governor(mapping.write) if args.write else None
        write_log = WriteLog(writes_path) if (writes_path and governor) else None
        controller = _controller(args, cfg, backend, shadow) if governor else None
        page = None
        if args.page is not None:
            from twin.live.page import LivePage

            page = LivePage(mapping.cell, args.page)
            _notice(f"twin: live page on {page.url}")
        import signal

        stop, stopped_by = asyncio.Event(), []
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):  # stop in order: the fallback written, the logs closed
            loop.add_signal_handler(sig, lambda sig=sig: (stopped_by.append(sig), stop.set()))
        try:
            await run_live(link, shadow, args.duration, args.every, args.json, governor, controller, write_log,
                           stop=stop, on_state=page.publish if page else None)
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
            if page is not None:
                page.close()
            if transport == "mqtt":
                link.stop()
            for f in (plant_log, write_log):
                if f is not None:
                    f.close()
        if log_path:
            _notice(f"twin: {plant_log.rows} cycles written to {log_path} (`twin validate --log {log_path}`)")
        if stopped_by:
            _notice("twin: interrupted" if stopped_by[0] == signal.SIGINT else "twin: terminated")
            return 130 if stopped_by[0] == signal.SIGINT else 143
        return 0

    return asyncio.run(main())


def _notice(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _controller(args, cfg, backend, shadow):
    """The registered controller ``--policy`` names, asked with an Observation built from the shadow."""
    from twin.control.base import Observation
    from twin.control.registry import make_controller

    ctl = make_controller(args.policy, cfg, backend.twin_cycle_table)

    def ask(sh) -> float:
        ct = sh.mean_ct("robot") or backend.expected_cycle_time(cfg.robot.initial_speed)
        cct = sh.mean_ct("operator") or ct
        obs = Observation(ct=ct, tct=ct, cct=cct, it=0.0, cit=0.0, sf=sh.speed_factor or cfg.robot.initial_speed,
                          bc=sh.buffer_level or 0, shift_progress=0.0, weekday=0, shift=0, t=0.0)
        return float(ctl(obs))

    return ask


def _cmd_plant_serve(args: argparse.Namespace) -> int:
    import numpy as np

    from twin.live import mqtt as lmqtt
    from twin.live import opcua as lopcua
    from twin.live.credentials import load_credentials, warn_insecure
    from twin.live.plant import LineEvents, ReplayEvents
    from twin.live.session import serve_plant

    cfg, mapping = _setup(args)
    creds = load_credentials(args.credentials)
    if args.certificate is not None and args.private_key is None:
        from twin.errors import TwinError

        raise TwinError("--certificate needs --private-key (the server's key)")
    transports = ("opcua", "mqtt") if args.transport == "both" else (_transport(args, mapping),)
    state = {"sf": cfg.robot.initial_speed}
    lo, hi = mapping.write.sf_min, mapping.write.sf_max
    if args.replay:
        source = ReplayEvents(args.replay, skew_s=args.skew)
    else:
        source = LineEvents(cfg, _backend(args, cfg), np.random.default_rng(args.seed), args.hours * 3600.0,
                            lambda: state["sf"], skew_s=args.skew)

    async def main() -> int:
        pubs, server, mq = [], None, None
        if "opcua" in transports:
            if args.certificate is None and not args.insecure:
                from twin.errors import TwinError

                raise TwinError("twin plant serve over OPC UA needs --certificate and --private-key (its "
                                "Basic256Sha256 endpoint), or --insecure on a test bench")
            if args.insecure:
                warn_insecure("the virtual plant's OPC UA server offers an unencrypted endpoint")
            users = {creds.user: creds.password.reveal()} if creds else None
            server = lopcua.PlantServer(mapping, args.endpoint, args.certificate, args.private_key, users,
                                        args.insecure)
            first = source.next_time()
            await server.start(None if first is None else first - 1e-3)
            pubs.append(server)
            _notice(f"twin: plant: OPC UA server on {server.endpoint}")
        if "mqtt" in transports:
            lmqtt.check_security(mapping, creds, args.insecure)
            host, port = _mqtt_host(args, mapping)
            mq = lmqtt.MqttPublisher(mapping, host, port, creds)
            pubs.append(mq)
            _notice(f"twin: plant: publishing to the MQTT broker at {host}:{port}")

        from twin.live.session import PlantWrite

        write = PlantWrite(state, lo, hi, cfg.robot.initial_speed, server, mq)
        try:
            sent = await serve_plant(source, args.speed, args.duration, pubs, write,
                                     watchdog_s=3.0 * mapping.write.heartbeat_s)
        finally:
            if server is not None:
                await server.stop()
            if mq is not None:
                mq.close()
        _notice(f"twin: plant: {sent} events sent")
        return 0

    return asyncio.run(main())


def _link_flags(p) -> None:
    p.add_argument("--mapping", default=None, help="the live mapping, a .toml file (default: the cell's live.toml)")
    p.add_argument("--transport", default=None, choices=("opcua", "mqtt") + (("both",) if "plant" in p.prog else ()),
                   help="the link (default: OPC UA when the mapping has it)")
    p.add_argument("--endpoint", default=None, help="the OPC UA endpoint, overriding the mapping's")
    p.add_argument("--broker", default=None, help="the MQTT broker as HOST:PORT, overriding the mapping's")
    p.add_argument("--credentials", default=None,
                   help="a TOML file with user and password (default: TWIN_LIVE_USER and TWIN_LIVE_PASSWORD)")
    p.add_argument("--insecure", action="store_true",
                   help="allow an unencrypted or anonymous link (a test bench; a warning is printed)")
    p.add_argument("--safety", default=None, choices=("ssm", "reduced_zone", "off"),
                   help="safety mode of the twin's line model, overriding the config's [safety] mode (default: the config's, ssm)")
    config_arg(p)


def add(sub) -> None:
    """Add ``live`` and ``plant`` to the sub-command parsers ``sub``."""
    p = sub.add_parser("live", help="follow the running cell over OPC UA or MQTT: shadow, forecast, drift")
    _link_flags(p)
    p.add_argument("--check", action="store_true",
                   help="read the mapping against the server and list what is missing or of the wrong type (over "
                        "MQTT: listen --duration seconds, 10 unless given, for each topic's payload)")
    p.add_argument("--duration", type=number(0.0, 1e7, lo_open=True), default=None,
                   help="stop after this many seconds (default: until interrupted)")
    p.add_argument("--every", type=number(0.0, 3600.0), default=5.0, help="print the shadow every so many seconds")
    p.add_argument("--log", default=None, help="write every cycle received as a plant log, a .csv file "
                                               "`twin validate` reads")
    p.add_argument("--write", action="store_true",
                   help="write the SF back to the plant (only where the mapping's [write] enables it)")
    p.add_argument("--write-log", default=None, help="log every SF write to this .csv file")
    p.add_argument("--policy", default="static", help="the controller proposing the SF with --write (default static)")
    p.add_argument("--connect-timeout", type=number(0.1, 600.0), default=5.0,
                   help="seconds a connection attempt may take (default 5)")
    p.add_argument("--json", action="store_true", help="print the shadow as one JSON object a line")
    p.add_argument("--page", type=integer(0, 65535), default=None,
                   help="serve the live page on http://127.0.0.1:PORT/ (0: a free port), updated as the shadow is")
    p.add_argument("--force", action="store_true", help="replace an existing --log or --write-log file")
    p.set_defaults(func=_cmd_live)

    plant = sub.add_parser("plant", help="a virtual plant for tests and demos")
    psub = plant.add_subparsers(dest="plant_command", required=True, parser_class=type(plant))
    s = psub.add_parser("serve", help="run a cell's line as a plant: an OPC UA server and an MQTT publisher")
    _link_flags(s)
    s.add_argument("--speed", type=number(0.01, 1e5), default=1.0,
                   help="plant seconds per wall second (default 1, real time)")
    s.add_argument("--duration", type=number(0.0, 1e7, lo_open=True), default=None,
                   help="stop after this many wall seconds (default: the run's end)")
    s.add_argument("--hours", type=number(0.0, 24.0 * 260, lo_open=True), default=8.0,
                   help="plant hours of the line to run (default 8)")
    s.add_argument("--replay", default=None, help="replay a recorded cycles log instead of running the line")
    s.add_argument("--skew", type=number(-86400.0, 86400.0), default=0.0,
                   help="seconds added to the plant's clock (a clock that is off; default 0)")
    s.add_argument("--certificate", default=None, help="the server's certificate (DER or PEM)")
    s.add_argument("--private-key", default=None, help="the server's private key (PEM)")
    s.add_argument("--backend", default="calibrated", choices=("calibrated", "physics"),
                   help="robot backend (default calibrated)")
    seed_arg(s, "the line")
    s.set_defaults(func=_cmd_plant_serve)
