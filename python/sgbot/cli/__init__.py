"""The ``sgbot`` command line: one module per command, one frame, one set of shared flags.

* :mod:`.main`: the frame (``sgbot`` and ``python -m sgbot``): the table of commands
  (:data:`~sgbot.cli.main.COMMANDS`), :func:`~sgbot.cli.main.build_parser`, :func:`~sgbot.cli.main.main`.
  It imports only the module of the command being run.
* :mod:`.common`: the flags every command spells the same way (``--seed``, ``--out``,
  ``--workers`` for processes, ``--threads`` for threads, ``--no-progress``/``--quiet``, ``--data``,
  ``--executor`` ...), :func:`~sgbot.cli.common.default_of` (defaults read from the settings
  dataclasses that own them) and the error wrapper (bad input: one line on stderr, exit 2).
* One module per command, each with ``register(parser)``: :mod:`.demo` (and :mod:`.demo_report`),
  :mod:`.rearrange`, :mod:`.core_demo`, :mod:`.graph`, :mod:`.dataset`, :mod:`.train` (and
  :mod:`.train_benchmark`), :mod:`.imagine`, :mod:`.evaluate`, :mod:`.ambiguity`, :mod:`.report`,
  :mod:`.baseline`.

The top floor of the package: it may import every other floor; nothing below imports it.
"""
