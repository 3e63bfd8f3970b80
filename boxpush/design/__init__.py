"""Design search: Optuna studies over any train.py config key (``design.py``, docs/design_search.md).

``schema`` the search's typed settings; ``storage`` where a study is kept and which trials are alive;
``trial`` one trial's config, run folder and score; ``search`` the worker loop; ``report`` tables and figures
of a study; ``confirm`` the best design against the base design on fresh replicas; ``entry`` what design.py
does once Hydra has composed its config.
"""
