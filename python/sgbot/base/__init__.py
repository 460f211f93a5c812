"""The ground floor: small helpers every stage shares.  Imports nothing else of sgbot.

* :mod:`~sgbot.base.vocab` -- the authors' object classes and relations (ids, spellings, colours).
* :mod:`~sgbot.base.checks` -- argument conversion with errors that name the argument
  (:func:`~sgbot.base.checks.as_int`, ``as_points``, ``as_rigid``, ...).
* :mod:`~sgbot.base.files` -- atomic writes (``atomic_write`` and its bytes, text and figure
  forms), ``read_bytes`` / ``read_json`` with one-line errors, the user cache folder.
* :mod:`~sgbot.base.hashing` -- ``stable_seed`` and ``hash_json`` (the same on every machine).
* :mod:`~sgbot.base.transforms` -- rigid transforms: poses from ``(x, y, z, yaw)``, yaw, tilt and
  rotation angles, quaternions.
* :mod:`~sgbot.base.version` -- ``__version__`` and the git description for provenance records.
* :mod:`~sgbot.base.lazy` (lazy package exports), :mod:`~sgbot.base.parallel` (one Ray task per
  job), :mod:`~sgbot.base.threads` (torch's thread count for a block).

Heavy optional dependencies (Ray, torch) are imported only inside the functions that need them.
"""
