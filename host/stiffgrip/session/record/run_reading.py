"""A run folder read for the inspection: summary.json and session.mcap into a `RunData`.

    run = read_run("runs/x")           # inspection.run_data.RunData, or InspectionError

The log is read with `log_reader` (a log cut short reads as far as it goes); the samples are
the /estimate messages that went to the fit (compression and force both logged), the phases
the /phase messages, the object the summary's `object.name` (the sponge when absent), the
gripper (eq. 3, k_g) the logged estimation settings', the servo's readings /gripper.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...inspection.errors import InspectionError
from ...inspection.run_data import RunData, Samples, ServoSamples, object_name_of
from ...toml_files import read_json_object
from .log_reader import LoggedMessage, SessionLogError, read_session_log, require_usable
from .session_log import ESTIMATE_TOPIC, GRIPPER_TOPIC, LOG_NAME, PHASE_TOPIC
from .summary_files import SUMMARY_NAME


def read_run(folder: str | Path) -> RunData:
    """The run in folder (a session's or a replay's run folder)."""
    folder = Path(folder)
    if not folder.is_dir():
        what = "is a file" if folder.exists() else "does not exist"
        raise InspectionError(f"{folder} {what}: not a run folder; give the folder a session "
                              "wrote (--out)")
    summary_path, log_path = folder / SUMMARY_NAME, folder / LOG_NAME
    if not summary_path.is_file() or not log_path.is_file():
        missing = SUMMARY_NAME if not summary_path.is_file() else LOG_NAME
        raise InspectionError(f"{folder} is not a run folder (it has no {missing}); give the "
                              "folder a session wrote (--out)")
    summary = read_json_object(summary_path, InspectionError, "the run's summary")
    if summary.get("aborted"):
        raise InspectionError(f"{folder} holds an aborted run ({summary.get('abort_reason')}); "
                              "it has no result to inspect")
    try:
        contents = read_session_log(log_path,
                                    topics=[ESTIMATE_TOPIC, PHASE_TOPIC, GRIPPER_TOPIC])
        require_usable(contents, ESTIMATE_TOPIC, stream="position updates",
                       purpose="nothing to inspect")
    except SessionLogError as error:
        raise InspectionError(str(error)) from None
    rows = [(m.data.get("t_s"), m.data.get("compression_m"), m.data.get("force_n"))
            for m in contents.topic(ESTIMATE_TOPIC) if m.data.get("fitted")]
    rows = [row for row in rows if None not in row]
    table = np.array(rows, dtype=float).reshape(-1, 3)
    phases = tuple((float(m.data["t_s"]), str(m.data["phase"]))
                   for m in contents.topic(PHASE_TOPIC)
                   if "t_s" in m.data and "phase" in m.data)
    contact = summary.get("contact_t_s")
    try:
        pipeline = contents.pipeline_config()
    except SessionLogError as error:
        raise InspectionError(str(error)) from None
    return RunData(str(folder), object_name_of(summary),
                   Samples(table[:, 0], table[:, 1], table[:, 2]), phases,
                   float(contact) if isinstance(contact, int | float) else None,
                   None if pipeline is None else pipeline.estimation.gripper,
                   _servo_samples(contents.topic(GRIPPER_TOPIC)))


def _servo_samples(messages: list[LoggedMessage]) -> ServoSamples | None:
    """The /gripper readings with an angle, a goal and a torque (None: none has all)."""
    keys = ("t_s", "theta_rad", "goal_rad", "torque_nm")
    rows = [tuple(m.data.get(key) for key in keys) for m in messages]
    rows = [row for row in rows if all(isinstance(v, int | float) for v in row)]
    if not rows:
        return None
    table = np.array(rows, dtype=float)
    return ServoSamples(*(table[:, k] for k in range(4)))
