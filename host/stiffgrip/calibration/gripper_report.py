"""The calibration's report: `gripper_calibration.json` (every measured point, the fit or the
refusal) and `gripper_calibration.png` (deflection against force with the line, residuals,
and the camera's view of the jaw). Written even when the fit is refused, so nothing measured
is lost."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from ..result_files import save_figure, write_result
from .gripper_fit import ComplianceFit, SqueezeRecord

NAME = "gripper_calibration"


def report_dict(record: SqueezeRecord, fit: ComplianceFit | None, *, refusal: str = "",
                extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Plain data for the JSON: SI values, keys carrying their units."""
    result: dict[str, Any] = {
        "format": "stiffgrip-gripper-calibration", "version": 1,
        "contact_x_m": record.contact_x_m, "contact_force_n": record.contact_force_n,
        "baseline_force_n": record.baseline_force_n, "encoder_count_m": record.count_m,
        "force_limit_n": record.force_limit_n, "stop_reason": record.stop_reason,
        "points": [dataclasses.asdict(p) for p in record.points],
        "approach": {"x_m": list(record.approach_x_m), "marker_px": list(record.approach_p_px)},
        "camera_scale": None if record.camera_scale is None
        else dataclasses.asdict(record.camera_scale),
        "refusal": refusal or None,
        **(extra or {}),
    }
    if fit is not None:
        result["fit"] = {
            "k_g_n_per_m": fit.k_g_n_per_m, "k_g_sigma_n_per_m": fit.k_g_sigma_n_per_m,
            "k_g_n_per_cm": fit.k_g_n_per_cm, "compliance_m_per_n": fit.compliance_m_per_n,
            "x_contact_m": fit.x_contact_m, "r_squared": fit.r_squared,
            "residual_rms_m": fit.residual_rms_m, "points_used": fit.points_used,
            "forces_n": fit.forces_n, "deflections_m": fit.deflections_m,
            "residuals_m": fit.residuals_m,
            "camera": None if fit.camera is None else dataclasses.asdict(fit.camera),
        }
    return result


def write_report(out_dir: Path, record: SqueezeRecord, fit: ComplianceFit | None, *,
                 refusal: str = "", extra: dict[str, Any] | None = None) -> tuple[Path, Path]:
    """Write the JSON and the PNG into out_dir; returns their paths."""
    json_path = write_result(out_dir, NAME, report_dict(record, fit, refusal=refusal,
                                                        extra=extra))
    return json_path, _plot(record, fit, refusal, out_dir / f"{NAME}.png")


def _plot(record: SqueezeRecord, fit: ComplianceFit | None, refusal: str, path: Path) -> Path:
    import matplotlib.pyplot as plt

    figure, (bend, resid) = plt.subplots(2, 1, figsize=(7, 7), sharex=True,
                                         gridspec_kw={"height_ratios": [3, 1]})
    force = np.array([p.force_n for p in record.points])
    x_motor = np.array([p.x_motor_m for p in record.points])
    x_c = fit.x_contact_m if fit is not None else record.contact_x_m
    bend.plot(force, (x_motor - x_c) * 1e3, "o", color="tab:green",
              label="encoder: x_motor - x_c")
    if record.camera_scale is not None:
        seen = [(p.force_n, p.marker_px) for p in record.points if p.marker_px is not None]
        if seen:
            f_cam, p_cam = np.array(seen).T
            bend.plot(f_cam, (record.camera_scale.travel_m(p_cam) - x_c) * 1e3, "s",
                      color="tab:red", mfc="none", label="camera: jaw - x_c")
    if fit is not None:
        line = np.array([0.0, force.max()])
        bend.plot(line, line * fit.compliance_m_per_n * 1e3, "-", color="tab:blue",
                  label=f"k_g = {fit.k_g_n_per_m:.0f} +- {fit.k_g_sigma_n_per_m:.0f} N/m, "
                        f"R^2 = {fit.r_squared:.4f}")
        resid.plot(fit.forces_n, fit.residuals_m * 1e6, "o", color="tab:blue")
        resid.axhline(record.count_m * 1e6 / 2, color="grey", ls=":", lw=0.8)
        resid.axhline(-record.count_m * 1e6 / 2, color="grey", ls=":", lw=0.8)
    bend.set_ylabel("deflection (mm)")
    bend.set_title("gripper compliance on a rigid block" + (f"\nREFUSED: {refusal[:90]}"
                                                           if refusal else ""))
    bend.legend(loc="upper left", fontsize=8)
    bend.grid(alpha=0.3)
    resid.set_xlabel("force (N)")
    resid.set_ylabel("residual (um)\n(dotted: +-1/2 count)")
    resid.grid(alpha=0.3)
    figure.tight_layout()
    return save_figure(figure, path)
