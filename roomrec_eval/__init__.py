"""roomrec_eval: everything around the daemon that is not the daemon.

The evaluations of the README's Results section (``roomrec eval carmen|replay|duplicates|
paper``), the demo (``roomrec demo``) and the launcher that runs a daemon in a child process.
They use ``roomrec_core`` directly and drive the daemon only over HTTP: nothing here imports
``service``, and ``service`` imports nothing from here except the ``roomrec`` command, which
mounts these sub-commands (:func:`roomrec_eval.cli.add_subcommands`).
"""
