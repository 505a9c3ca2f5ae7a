"""The steps chained into whole commands: ``build`` (scan → stage), ``shot`` (``usdanim sketch``: strokes → shot),
``demo``, ``preview``, ``evaluation`` (``usdanim eval``), and the demo's strokes (``demo_strokes``). ``cli.py`` calls
these; they call the steps and ``usd/``."""
