"""The arm as equations and numbers: parameters, the energies' terms, the dynamics, the cases, the
state maps, the MJCF generated from the parameters, the forms and their symbolic versions, metrics,
the result type, the paper's printed numbers, the budgets and the file writing they share.

==================  ===========================================================
module              what
==================  ===========================================================
``params``          :class:`ArmParams` and the variants (the one source of every number)
``arm_terms``       the mass matrix, Coriolis and gravity terms, written once over ``xp``
``dynamics``        the state derivative, the corrected and printed models
``cases``           the paper's cases 1–3 (reference, controllers, windows)
``statemap``        the paper's state ↔ MuJoCo's ``qpos``/``qvel``
``mjcf``            the MJCF generated from :class:`ArmParams`
``forms``           the namespace (``xp``) the formulas are written over
``symbolic``        CasADi versions of the forms
``metrics``         errors over windows, reductions
``result``          :class:`SimResult` and its NPZ format
``paper``           the numbers the paper prints
``budgets``         sample-rate and step-count limits
``fileio``          all-or-nothing file writing
==================  ===========================================================

Importing this package imports none of its modules.
"""
