"""`ltdom cell check` (bring-up of a real cell) and `ltdom calibrate` (hand-eye from ChArUco views).

Drivers, OpenCV and the fakes are imported inside the commands so that `ltdom --help` stays fast and a
sim install never imports ur_rtde or pyrealsense2.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console

if TYPE_CHECKING:
    from hardware.factory import CellConfig, Injections

app = typer.Typer(no_args_is_help=True, help="Bring up and check a real robot cell.")
calibrate_app = typer.Typer(no_args_is_help=True, help="Calibrate a real robot cell.")

ConfigArg = Annotated[
    Path, typer.Option("--config", "-c", help="Cell config (YAML/JSON), or an actor config.")
]


@dataclass
class Step:
    """One line of the check report: ok is None when the step could not run (a step it needs failed)."""

    name: str
    ok: bool | None
    detail: str


def _pose(p: Any) -> str:
    x, y, z = p.position
    return f"({x:.3f}, {y:.3f}, {z:.3f}) m, yaw {p.yaw_deg:.1f} deg, tilt {p.theta_deg:.1f} deg"


def load_cell_config(path: Path) -> CellConfig:
    """A CellConfig from a cell file, or from the hardware section of an actor config; one-line errors."""
    import yaml

    from hardware.factory import CellConfig
    from shared.config import ConfigError, load_config

    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"config {path} is not valid YAML: {' '.join(str(exc).split())}") from None
    if isinstance(raw, dict) and isinstance(raw.get("hardware"), dict):
        from actor.config import ActorConfig

        return load_config(ActorConfig, path).hardware
    return load_config(CellConfig, path)


def run_check(
    cfg: CellConfig,
    *,
    fake: bool = False,
    broken: str | None = None,
    report: Callable[[Step], None] | None = None,
) -> list[Step]:
    """Connect each device, read each sensor, bias the F/T, cycle each finger, move 1 mm and back."""
    import numpy as np

    from hardware.arm.factory import make_arm
    from hardware.camera.factory import make_camera
    from hardware.factory import Injections
    from hardware.ft.factory import make_ft
    from hardware.hand.base import ValveHandConfig
    from hardware.hand.factory import make_hand
    from hardware.tactile.factory import make_tactile
    from hardware.watchdog import GuardedArm

    steps: list[Step] = []
    devices: dict[str, Any] = {}
    rig = None

    def record(name: str, ok: bool | None, detail: str) -> None:
        step = Step(name, ok, detail)
        steps.append(step)
        if report is not None:
            report(step)

    def attempt(name: str, needs: tuple[str, ...], fn: Callable[[], str]) -> None:
        missing = [n for n in needs if n not in devices]
        if missing:
            record(name, None, f"skipped: needs {', '.join(missing)}")
            return
        try:
            record(name, True, fn())
        except Exception as exc:
            record(name, False, f"{type(exc).__name__}: {' '.join(str(exc).split())}")

    inject: Injections
    if fake:
        from hardware.fakes.rig import FakeRig

        rig = FakeRig(cfg, "check", broken)
        dcfg, inject = rig.config, rig.injections
        world = inject.world
    else:
        if cfg.kind != "real":
            raise ValueError(f"cell kind is {cfg.kind!r}: `cell check` checks a real cell (or use --fake)")
        dcfg, inject, world = cfg, Injections(), None
    try:

        def connect(name: str, make: Callable[[], Any], describe: Callable[[Any], str]) -> Callable[[], str]:
            def go() -> str:
                devices[name] = make()
                return describe(devices[name])

            return go

        attempt(
            "connect arm",
            (),
            connect(
                "arm",
                lambda: make_arm(dcfg.arm, world, inject.ur_backend),
                lambda a: f"{type(a).__name__} at {getattr(a, 'host', '-')}, fingertip at {_pose(a.pose())}",
            ),
        )

        def hand() -> Any:
            io = None
            if isinstance(dcfg.hand, ValveHandConfig) and dcfg.hand.host is None:
                if "arm" not in devices:
                    raise RuntimeError("the valves share the arm's RTDE IO, and the arm is not connected")
                io = devices["arm"].io_interface()
            return make_hand(dcfg.hand, world, io, inject.ur_backend)

        attempt(
            "connect hand", (), connect("hand", hand, lambda h: f"{type(h).__name__}, fingers {h.state()}")
        )
        attempt("connect ft", (), connect("ft", lambda: make_ft(dcfg.ft, world), lambda f: type(f).__name__))
        attempt(
            "connect camera",
            (),
            connect(
                "camera",
                lambda: make_camera(dcfg.camera, world, inject.camera_stream),
                lambda c: f"{type(c).__name__}, {c.intrinsics.width}x{c.intrinsics.height}",
            ),
        )
        for finger in ("index", "thumb"):

            def is_open(f: str = finger) -> bool:
                h = devices.get("hand")
                if h is None:
                    return True
                s = h.state()
                return not (s.index_inflated if f == "index" else s.thumb_inflated)

            attempt(
                f"connect tactile {finger}",
                (),
                connect(
                    f"tactile_{finger}",
                    lambda f=finger, o=is_open: make_tactile(
                        dcfg.tactile, world, f, inject.tactile_capture.get(f), o
                    ),  # type: ignore[misc]
                    lambda t: type(t).__name__,
                ),
            )

        def frame() -> str:
            fr = devices["camera"].capture()
            valid = float(np.mean(np.isfinite(fr.depth) & (fr.depth > 0)))
            i = fr.intrinsics
            if valid < 0.5:
                raise RuntimeError(f"only {valid:.0%} of the depth image is valid")
            return f"{fr.color.shape[1]}x{fr.color.shape[0]}, {valid:.0%} valid depth, fx={i.fx:.1f} fy={i.fy:.1f}"

        attempt("camera frame", ("camera",), frame)
        for finger in ("index", "thumb"):

            def touch(f: str = finger) -> str:
                fr = devices[f"tactile_{f}"].read()
                if fr.field.shape != (25, 25, 3) or not np.isfinite(fr.field).all():
                    raise RuntimeError(f"bad field {fr.field.shape}")
                return f"raw {fr.raw.shape}, max |field| {np.abs(fr.field).max():.3f} mm"

            attempt(f"tactile {finger} frame", (f"tactile_{finger}",), touch)

        def bias() -> str:
            ft = devices["ft"]
            ft.bias()
            w = ft.read()
            f = float(np.linalg.norm(w.force))
            if f > 1.0:
                raise RuntimeError(f"|F| = {f:.2f} N right after biasing")
            return f"|F| = {f:.3f} N, |T| = {float(np.linalg.norm(w.torque)):.4f} Nm after bias"

        attempt("ft bias", ("ft",), bias)
        for finger in ("index", "thumb"):

            def cycle(f: str = finger) -> str:
                h = devices["hand"]
                up = h.inflate(f)
                if not (up.index_inflated if f == "index" else up.thumb_inflated):
                    raise RuntimeError(f"{f} did not inflate: {up}")
                down = h.deflate(f)
                if down.index_inflated or down.thumb_inflated:
                    raise RuntimeError(f"{f} did not deflate: {down}")
                return "inflated and deflated"

            attempt(f"inflate/deflate {finger}", ("hand",), cycle)

        def nudge() -> str:
            arm = devices["arm"]
            guarded = GuardedArm(arm, devices["ft"], devices["hand"], dcfg.arm, dcfg.watchdog)
            start = arm.pose()
            guarded.move_relative(0.0, -1.0, 0.0)
            up_mm = (arm.pose().z - start.z) * 1000.0
            guarded.move_to(start)
            back_mm = float(np.linalg.norm(arm.pose().xyz - start.xyz)) * 1000.0
            if abs(up_mm - 1.0) > 0.3 or back_mm > 0.3:
                raise RuntimeError(f"moved {up_mm:.2f} mm up (want 1), came back within {back_mm:.2f} mm")
            return f"up {up_mm:.2f} mm and back within {back_mm:.2f} mm"

        attempt("arm 1 mm and back", ("arm", "ft", "hand"), nudge)

        def stop() -> str:
            if "hand" in devices:
                devices["hand"].deflate("both")
            if "arm" in devices:
                devices["arm"].stop()
            return "fingers deflated, arm stopped"

        attempt("safe stop", (), stop)
    finally:
        for name in reversed(list(devices)):
            try:
                devices[name].close()
            except Exception as exc:
                record(f"close {name}", False, f"{type(exc).__name__}: {exc}")
        if rig is not None:
            rig.close()
    return steps


@app.command("check")
def check(
    config: ConfigArg,
    fake: Annotated[
        bool, typer.Option("--fake", help="Run against the protocol-level fakes instead of devices.")
    ] = False,
    break_fake: Annotated[
        str | None,
        typer.Option("--break-fake", help="With --fake: break one fake (arm, hand, ft, camera, tactile)."),
    ] = None,
) -> None:
    """Connect each device, read a frame, bias the F/T, cycle each finger, move 1 mm and back; pass/fail per step."""
    from shared.config import ConfigError

    console = Console()
    err = Console(stderr=True)
    if break_fake is not None and not fake:
        err.print("--break-fake needs --fake")
        raise typer.Exit(2)
    try:
        cfg = load_cell_config(config)
    except ConfigError as exc:
        err.print(f"config: {exc}", markup=False, highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None

    def show(step: Step) -> None:
        mark = (
            "[green]PASS[/green]"
            if step.ok
            else "[red]FAIL[/red]"
            if step.ok is False
            else "[yellow]SKIP[/yellow]"
        )
        console.print(f"{mark}  {step.name:<24} ", end="", soft_wrap=True)
        console.print(step.detail, markup=False, highlight=False, soft_wrap=True)

    try:
        steps = run_check(cfg, fake=fake, broken=break_fake, report=show)
    except ValueError as exc:
        err.print(str(exc), markup=False, highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    failed = [s.name for s in steps if s.ok is False]
    skipped = [s.name for s in steps if s.ok is None]
    if failed or skipped:
        console.print(
            f"[red]cell check failed:[/red] {', '.join(failed) or 'none'}"
            + (f"; skipped: {', '.join(skipped)}" if skipped else ""),
            soft_wrap=True,
        )
        raise typer.Exit(1)
    console.print(f"[green]cell check passed[/green] ({len(steps)} steps{', fakes' if fake else ''})")


@calibrate_app.command("hand-eye")
def hand_eye(
    config: ConfigArg,
    recording: Annotated[Path, typer.Option(help="Directory with samples.yaml and the images.")],
    method: Annotated[str, typer.Option(help="tsai, park, horaud, andreff or daniilidis.")] = "park",
    min_corners: Annotated[int, typer.Option(min=4, help="Fewest ChArUco corners for a usable view.")] = 6,
    dry_run: Annotated[bool, typer.Option(help="Print the result without writing the config.")] = False,
) -> None:
    """Solve camera-to-flange from recorded flange poses and ChArUco views; write it into the cell config."""
    from hardware.calibration import calibrate_recording, write_calibration
    from hardware.errors import HardwareError

    console = Console()
    try:
        cal, notes = calibrate_recording(recording, method, min_corners)
    except (HardwareError, ValueError) as exc:
        Console(stderr=True).print(
            f"calibration failed: {exc}", markup=False, highlight=False, soft_wrap=True
        )
        raise typer.Exit(1) from None
    for note in notes:
        console.print(note, markup=False, highlight=False, soft_wrap=True)
    console.print(
        f"camera -> flange from {cal.samples} views: residual {cal.residual_mm:.2f} mm, {cal.residual_deg:.3f} deg"
    )
    if dry_run:
        return
    try:
        where = write_calibration(config, cal)
    except Exception as exc:
        Console(stderr=True).print(
            f"cannot write {config}: {exc}", markup=False, highlight=False, soft_wrap=True
        )
        raise typer.Exit(1) from None
    console.print(f"wrote calibration into {config} ({where} config), dated {cal.date}")


@calibrate_app.command("record")
def record(
    config: ConfigArg,
    out: Annotated[Path, typer.Option(help="Directory to write samples.yaml and images into.")],
    samples: Annotated[int, typer.Option(min=3, help="Views to record.")] = 12,
) -> None:
    """Record flange poses and colour images: move the robot (freedrive) so the board is seen, press Enter."""
    import cv2
    import yaml

    from hardware.arm.factory import make_arm
    from hardware.arm.ur5 import UR5Arm
    from hardware.camera.factory import make_camera
    from hardware.geometry import matrix_to_ur

    cfg = load_cell_config(config)
    arm = make_arm(cfg.arm, None)
    if not isinstance(arm, UR5Arm):
        arm.close()
        raise typer.BadParameter("recording needs a ur5 arm (flange poses)", param_hint="--config")
    camera = make_camera(cfg.camera, None)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    try:
        for n in range(samples):
            input(f"view {n + 1}/{samples}: move the robot so the board is in view, then press Enter ")
            flange = arm.flange_in_base()
            frame = camera.capture()
            name = f"sample_{n:03d}.png"
            cv2.imwrite(str(out / name), frame.color)

            rows.append({"flange_pose": matrix_to_ur(flange), "image": name})
        i = camera.intrinsics
        doc = {
            "intrinsics": {
                "fx": i.fx,
                "fy": i.fy,
                "cx": i.cx,
                "cy": i.cy,
                "width": i.width,
                "height": i.height,
            },
            "samples": rows,
        }
        (out / "samples.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    finally:
        camera.close()
        arm.close()
    print(f"recorded {len(rows)} views into {out}", file=sys.stderr)
