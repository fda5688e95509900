"""``fogdc tune``: an Optuna study over the node's parameters, scored by replaying bags.

``space`` reads and checks SPACE.yaml against the parameter table (``node_params``),
``metrics`` scores one replayed bag, ``study`` runs the search (journal file or any
SQLAlchemy URL, local processes or a Dask cluster through ``fleet``) and writes best.yaml.
"""
