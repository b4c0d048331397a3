"""The command lines: ``run``, ``analyze``, ``identify``, ``view`` (and the sweep's, in
:mod:`flexarm_mj.sweep`), their shared flags (:mod:`.flags`) and their signal and error boundary
(:mod:`.boundary`). ``python -m flexarm_mj COMMAND`` runs any of them; ``python -m flexarm_mj.run``,
``.view`` and ``.mjcf`` remain. Importing this package imports none of its modules, so that
``--help`` answers before the heavy libraries load.
"""
