"""tandem export RUN --to foxglove|rosbag2 --out PATH: a run's recording for other tools.

* ``--to foxglove --out run_fg.mcap``: an MCAP file with Foxglove's schemas (foxglove-sdk's
  writer), the channels of the live view (``tandem up --foxglove``): open it in Foxglove with
  docs/foxglove_layout.json;
* ``--to rosbag2 --out run_bag``: a rosbag2 directory (MCAP storage, CDR, the ROS 2 message
  definitions: Twist, Odometry, PointCloud2, TFMessage, Path, Joy, PoseStamped), for
  ``ros2 bag info`` / ``ros2 bag play``.

Either is a pure function of the recording (services/recorder ``read_run``: also a file cut
by a kill); the recording itself is never changed. Without ``--to``: the recorder's own
formats (``--format mcap|jsonl``, see ``tandem export --help`` without --to).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from services.common.scenario import Scenario, ScenarioError, load_scenario
from services.recorder.core.mcap_io import ReadReport, read_run
from shared_msgs.errors import TandemError

__all__ = ["export_foxglove", "export_rosbag2", "run_segments", "ExportReport", "ExportError", "main"]

TARGETS = ("foxglove", "rosbag2")


class ExportError(TandemError, RuntimeError):
    """The export cannot be written (the message says why)."""


@dataclass
class ExportReport:
    read: ReadReport = field(default_factory=ReadReport)
    written: dict[str, int] = field(default_factory=dict)  # output channel / topic -> messages
    rejected: dict[str, int] = field(default_factory=dict)  # source topic -> messages that could not be converted

    def describe(self) -> str:
        s = f"{sum(self.written.values())} messages on {len(self.written)} channels from {self.read.describe()}"
        if self.rejected:
            s += "; not converted: " + ", ".join(f"{n} on {k}" for k, n in sorted(self.rejected.items()))
        return s


def run_segments(src: Path) -> list[Path]:
    """The recording(s) of a run dir (segments before recorder restarts first), or the file itself."""
    if src.is_file():
        return [src]
    before = sorted(src.glob("run.before-restart-*.mcap"), key=lambda p: int(p.stem.rsplit("-", 1)[-1]))
    return [*before, src / "run.mcap"]


def _messages(paths: list[Path], report: ReadReport) -> list[tuple[str, Any]]:
    return list(read_run(paths, report=report))


def _progress(msgs: list[tuple[str, Any]], label: str) -> Iterator[tuple[str, Any]]:
    from .progress import Progress

    bar = Progress(len(msgs), label)
    step = max(1, len(msgs) // 20)
    for i, m in enumerate(msgs):
        yield m
        if (i + 1) % step == 0 or i + 1 == len(msgs):
            bar.advance(step if (i + 1) % step == 0 else (i + 1) % step)


def export_foxglove(paths: list[Path], out: Path, scenario: Scenario | None, progress: bool = False) -> ExportReport:
    """The recording as an MCAP with Foxglove's schemas: the live view's channels, every scan."""
    import foxglove

    from services.viewer.core import ViewerCore, ViewerCoreConfig, ViewerInputError, log_out, open_channels

    rep = ExportReport()
    msgs = _messages(paths, rep.read)
    core = ViewerCore(scenario, ViewerCoreConfig(lidar_hz=0.0, truth_hz=50.0, commands_hz=0.0))
    tmp = out.with_name(out.name + ".part")
    ctx = foxglove.Context()
    channels = open_channels(ctx)
    try:
        with foxglove.open_mcap(tmp, allow_overwrite=True, context=ctx):
            t0 = min((m.header.stamp_ns for _, m in msgs), default=0)
            for o in core.room(max(0, t0)):
                rep.written[o.channel] = rep.written.get(o.channel, 0) + log_out(channels, [o])
            for name, msg in _progress(msgs, "export foxglove") if progress else msgs:
                try:
                    outs = core.feed(name, msg)
                except ViewerInputError:
                    rep.rejected[name] = rep.rejected.get(name, 0) + 1
                    continue
                for o in outs:
                    rep.written[o.channel] = rep.written.get(o.channel, 0) + log_out(channels, [o])
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return rep


def export_rosbag2(paths: list[Path], out: Path, scenario: Scenario | None, progress: bool = False) -> ExportReport:
    """The recording as a rosbag2 directory (MCAP storage, CDR, ROS 2 message definitions)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from services.viewer.ros_msgs import ROS_TOPICS, RosConverter, RosInputError, typestore

    if out.exists():
        raise ExportError(f"{out} exists: a rosbag2 is a new directory (remove it or choose another --out)")
    rep = ExportReport()
    msgs = _messages(paths, rep.read)
    ts = typestore()
    conv = RosConverter(ts, scenario)
    conns: dict[str, Any] = {}
    done = False
    try:  # written in place (the bag's metadata names its storage file after the directory), removed on failure
        with Writer(out, version=8, storage_plugin=StoragePlugin.MCAP) as w:
            for name, msg in _progress(msgs, "export rosbag2") if progress else msgs:
                try:
                    rows = conv.feed(name, msg)
                except RosInputError:
                    rep.rejected[name] = rep.rejected.get(name, 0) + 1
                    continue
                for topic, typename, rmsg, t in rows:
                    c = conns.get(topic)
                    if c is None:
                        c = conns[topic] = w.add_connection(
                            topic, ROS_TOPICS[topic], typestore=ts, offered_qos_profiles=[_qos(topic)]
                        )
                    w.write(c, max(0, t), ts.serialize_cdr(rmsg, typename))
                    rep.written[topic] = rep.written.get(topic, 0) + 1
        done = True
    finally:
        if not done:
            shutil.rmtree(out, ignore_errors=True)
    return rep


def _qos(topic: str) -> Any:
    """What a ROS 2 publisher of the topic offers: reliable, volatile, keep last 10; /tf_static latched."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    forever = QosTime(9223372036, 854775807)  # ROS 2's "infinite" duration
    latched = topic == "/tf_static"
    return Qos(
        QosHistory.KEEP_LAST,
        1 if latched else 10,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        forever,
        forever,
        QosLiveliness.AUTOMATIC,
        forever,
        False,
    )


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--to" not in argv and not any(a.startswith("--to=") for a in argv):
        from services.recorder.export import main as recorder_export

        if any(a in ("-h", "--help") for a in argv):
            print(__doc__)
        return recorder_export(argv)
    p = argparse.ArgumentParser(
        prog="tandem export", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("src", help="a run directory (its run.mcap) or a recording")
    p.add_argument("--to", required=True, choices=TARGETS)
    p.add_argument("--out", required=True, help="foxglove: the .mcap file; rosbag2: a new directory")
    p.add_argument(
        "--scenario",
        default="",
        help="the run's scenario (default: the run dir's scenario.toml): room, cylinders, goal",
    )
    p.add_argument("--quiet", action="store_true", help="no progress display")
    a = p.parse_args(argv)
    src = Path(a.src)
    paths = run_segments(src)
    missing = [q for q in paths if not q.is_file()]
    if missing:
        print(f"tandem export: error: no recording at {missing[0]}", file=sys.stderr)
        return 2
    scenario = None
    sc_path = Path(a.scenario) if a.scenario else (src / "scenario.toml" if src.is_dir() else None)
    try:
        if a.scenario or (sc_path is not None and sc_path.is_file()):
            scenario = load_scenario(a.scenario or str(sc_path))
    except ScenarioError as exc:
        print(f"tandem export: error: {exc}", file=sys.stderr)
        return 2
    if scenario is None:
        print(
            "tandem export: no scenario (no scenario.toml, no --scenario): the room and goal are left out",
            file=sys.stderr,
        )
    fn = export_foxglove if a.to == "foxglove" else export_rosbag2
    try:
        rep = fn(paths, Path(a.out), scenario, progress=not a.quiet)
    except (OSError, ExportError) as exc:
        print(f"tandem export: error: {exc}", file=sys.stderr)
        return 1
    print(f"tandem export: {rep.describe()} -> {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
