"""The simulated line (`stiffgrip line`; host/docs/line.md): parts of a population grasped one
after another, each as a full fast session with the on-line verdict, against a reference
learned from the first good parts or given; the results in SQLite, line.json and a dashboard.

    parts       one part's grasp in a worker process (`grasp_part`)
    runner      the line: learning, inspecting, writing (`run_line`)
    database    results.sqlite: its schema, writing and reading
    statistics  the rates, the confusion table, the control chart's limits and Cpk
    dashboard   line.html
"""
