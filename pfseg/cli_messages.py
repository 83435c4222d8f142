"""What the commands print when they finish: a line of what was done, notes and warnings on stderr.

One function per command, each reading the report the library returned
(one shape for one object or several: :mod:`pfseg.reports`).
"""

from __future__ import annotations

import click

from .reports import LOST_SHOWN
from .results import CHANGED_DICE


def _shown(frames) -> str:
    return ", ".join(str(t) for t in frames[:LOST_SHOWN]) + (", ..." if len(frames) > LOST_SHOWN else "")


def _several(report) -> bool:
    """Whether the report is of several objects (each in its own folder); a version-1 one-object report has none."""
    return len(report.get("labels") or ()) > 1


def _objects(report) -> str:
    labels = report.get("labels")
    return f" of {len(labels)} objects ({', '.join(lab['name'] for lab in labels)})" if _several(report) else ""


def tracked(report: dict, out, quiet: bool) -> None:
    for w in report["warnings"]:  # even with --quiet: a batch log must show them, and the suspect frames
        click.echo(f"warning: {w}", err=True)
    if not quiet:
        click.echo(
            f"tracked {len(report['frames'])} frames{_objects(report)} with {report['method']} in "
            f"{report['timings']['total']:.1f} s; outputs in {out}/ (report.html, overview.png, masks/, report.json)"
        )
    bridged = [f for f in report["frames"] if f.get("bridge")]
    if bridged and not quiet:
        trust, gain = bridged[0].get("image_trust", 0.0), bridged[0].get("intensity_gain", 0.0)
        how = "the tracks from both outlines and the shape between" if trust > 0 else "the shape the outlines imply"
        how += ", its edge moved by the image" if gain > 0 else ""
        click.echo(
            f"filled {len(bridged)} frame(s) between {len(report.get('init', {}).get('key_frames', []))} outlined ones from both "
            f"sides: image trust {trust:.1f}, edge gain {gain:g} px measured on the outlines ({how}; "
            "report.json: calibration)"
            + (f"; {len(report['ended_frames'])} frame(s) beyond them left empty" if report.get("ended_frames") else "")
        )
    suspect = report["suspect_frames"]
    if suspect:
        click.echo(
            f"note: {len(suspect)} frame(s) flagged suspect, check them in overview.png: {_shown(suspect)} "
            "(report.json: suspect_reasons)",
            err=True,
        )


def smoothed(report: dict, out, quiet: bool) -> None:
    if not quiet:
        if _several(report):
            dice = ", ".join(f"{e['name']} {e['mean_dice_tracked_vs_smoothed']:.3f}" for e in report["labels"])
            changed = []
        else:
            dice = f"{report['mean_dice_tracked_vs_smoothed']:.3f}"
            changed = [f["index"] for f in report["frames"] if f["dice_tracked_vs_smoothed"] < CHANGED_DICE]
        click.echo(
            f"smoothed {len(report['frames'])} frames{_objects(report)} ({report['smoother']['method']}, "
            f"{report['smoother']['trajectories']} trajectories) in {report['timings']['total']:.1f} s; "
            f"mean Dice tracked vs smoothed {dice}; outputs in {out}/"
        )
        if changed:
            click.echo(
                f"note: smoothing changed {len(changed)} frame(s) (Dice with the track < {CHANGED_DICE}): "
                f"{_shown(changed)}",
                err=True,
            )
    for w in report["warnings"]:
        click.echo(f"warning: {w}", err=True)


def identified(result: dict, out, quiet: bool) -> None:
    if quiet:
        return
    if _several(result):
        found = ", ".join(f"{e['name']} K = {e['K']} (f_min = {e['f_min']:.4f})" for e in result["labels"])
        click.echo(f"{found}; outputs in {out}/ (sysid.json, labels/<object>/)")
        return
    click.echo(
        f"K = {result['K']} (f_min = {result['f_min']:.4f}, M = {result['M']} points, "
        f"{result['frames']} frames); outputs in {out}/ (psd.png, k_over_time.png, shape_models.png, sysid.json)"
    )
    shapes = result.get("shape_models") or {}
    errors = [f"{name.upper()} {shapes[name]['error']:.2e}" for name in ("nssa", "asm") if name in shapes]
    if errors:
        ratio = f" (ASM / NSSA {shapes['asm_over_nssa']:.2f})" if "asm_over_nssa" in shapes else ""
        click.echo(f"one-step shape modelling error: {', '.join(errors)}{ratio}")
    if shapes.get("nssa", {}).get("jumps"):
        click.echo(f"note: the shape's motion changes at frame(s) {shapes['nssa']['jumps']} (NSSA)", err=True)
    if result["changes"]:
        click.echo(f"note: the deformation changes at frame(s) {result['changes']} (see k_over_time.png)", err=True)
    several = result["components"]["frames_with_several"]
    if several:
        click.echo(f"note: {len(several)} frame(s) hold several components; the largest was used", err=True)


def ran(report: dict, out, quiet: bool) -> None:
    if quiet:
        return
    st = report["stages"]
    if _several(report):
        parts = [f"tracked {st['track']['frames']} frames{_objects(report)} ({st['track']['method']})"]
        if "smooth" in st:
            parts.append("smoothed")
        if "sysid" in st:
            parts.append(", ".join(f"{e['name']} K = {e['K']}" for e in st["sysid"]["labels"]))
    else:
        parts = [
            f"tracked {st['track']['frames']} frames ({st['track']['method']}"
            + (f", K = {st['track']['K']}" if st["track"]["K"] is not None else "")
            + ")"
        ]
        if "first_pass" in st:
            parts.insert(0, f"first pass measured K = {st['first_pass']['K_measured']}")
        if "smooth" in st:
            parts.append(
                f"smoothed (mean Dice tracked vs smoothed {st['smooth']['mean_dice_tracked_vs_smoothed']:.3f})"
            )
        if "sysid" in st:
            parts.append(f"K = {st['sysid']['K']} on the {st['sysid']['source']} masks")
    click.echo("; ".join(parts) + f"; {report['timings']['total']:.1f} s; outputs in {out}/")
    suspect = st["track"]["suspect_frames"]
    if suspect:
        click.echo(f"note: {len(suspect)} frame(s) flagged suspect: {suspect[:20]}", err=True)
