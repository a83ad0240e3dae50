"""The wiring layer: each stage of the pipeline (collect, teleop, embed, align, train,
evaluate, deploy, run) as one function over the packages below it. This is the only code
that imports across ``sim``, ``hw``, ``data``, ``embed``, ``align`` and ``policy``; the CLI
calls it (the rules are import-linter contracts in ``pyproject.toml``)."""
