"""``python -m eil.cli``: the ``eil`` command (what ``torchrun -m eil.cli`` runs)."""

from eil.cli import main

main()
