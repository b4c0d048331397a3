"""The lab controller exported as self-contained C: the SX printer (:mod:`.cprint`), the law's
counts-input sample (:mod:`.lab`), the files of ``python -m flexarm_mj export`` (:mod:`.package`)
and the compiled library as a controller of the package's engines (:mod:`.sil`)."""
