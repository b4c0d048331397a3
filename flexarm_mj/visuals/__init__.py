"""What a person looks at: off-screen video of the arm (:mod:`.render`) and Rerun recordings
(:mod:`.rerun_log` the streams, :mod:`.rerun_arm` the arm's geometry, :mod:`.rerun_blueprint`
the panels). Submodules are imported on demand (MuJoCo, matplotlib, Rerun load only here).
"""
