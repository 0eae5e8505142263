"""Inspection: stiffness features of a grasp, a reference learned from good parts, verdicts.

    features = extract_features(run, settings)        # features.py (a `RunData`: run_data.py)
    reference = learn_reference([features, ...])       # reference.py
    verdict = judge(features, reference)               # verdict.py: ok / nok with the reasons
    inspector = OnlineInspector(reference)             # online.py: the verdict during a squeeze

No rig and no session: a run folder is read into a `RunData` by
`session.record.run_reading.read_run`, the session decides on-line through
`session.inspecting`, and a reference is a TOML file (reference_file.py).
The rules (features, tolerances, the decision and its risk): host/docs/inspection.md.
"""
