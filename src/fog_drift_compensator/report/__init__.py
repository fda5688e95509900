"""Every plot and page the commands write: ``plots`` (shared figure code), ``replay``
(``fogdc replay --report``), ``allan`` (``fogdc allan``), ``progress`` (stderr progress)."""
