"""The paper's numbers (``../shared/paper/eil-paper.tex``, Tables 1-6), which every table eil
publishes shows beside ours, and the two ways a mean and its spread are written there."""

from __future__ import annotations

INPUTS = ("image", "image-action", "image-action-state")
SYMBOLS = {"image": "ψ_I", "image-action": "ψ_I,A", "image-action-state": "ψ_I,A,S"}

# (extraneous frames, total frames) of the paper's Table 5 (UVA by encoder inputs; "original":
# before filtering) and Table 6 (psi_I,A by method)
PAPER_TABLE5 = {
    "reach": {
        "original": (624, 2200),
        "image": (108, 1650),
        "image-action": (137, 2001),
        "image-action-state": (91, 1299),
    },
    "push": {
        "original": (624, 2489),
        "image": (58, 2245),
        "image-action": (63, 2245),
        "image-action-state": (144, 2323),
    },
    "stir": {
        "original": (624, 2040),
        "image": (34, 1221),
        "image-action": (48, 1338),
        "image-action-state": (17, 987),
    },
}
# success (%) of the paper's Table 3, by task and policy input ("state": with the gripper
# state, "image": without), in the columns BC, EIL(psi_I), EIL(psi_I,A), EIL(psi_I,A,S), Oracle
TABLE3_COLUMNS = ("BC", *INPUTS, "Oracle")
PAPER_TABLE3 = {
    task: {variant: dict(zip(TABLE3_COLUMNS, row, strict=True)) for variant, row in rows.items()}
    for task, rows in {
        "reach": {"state": (77, 85, 85, 80, 99), "image": (74, 70, 78, 88, 100)},
        "push": {"state": (66, 67, 77, 74, 97), "image": (57, 76, 79, 73, 100)},
        "stir": {"state": (55, 47, 74, 75, 100), "image": (54, 38, 83, 72, 100)},
    }.items()
}
PAPER_TABLE6 = {
    "reach": {"original": (624, 2200), "uva": (137, 2001), "dtw": (237, 2040), "nn": (152, 2040)},
    "push": {"original": (624, 2489), "uva": (63, 2245), "dtw": (180, 2440), "nn": (98, 2440)},
    "stir": {"original": (624, 2040), "uva": (48, 1338), "dtw": (357, 2040), "nn": (195, 2040)},
}

# paper Table 1: success rate (%), mean and std over its 3 training seeds
PAPER_SUCCESS = {
    "reach": {"Oracle": (100, 0), "EIL": (85, 3), "BC": (77, 4), "RL": (20, 5),
              "TCN": (80, 3), "RIL-Co": (82, 5), "Random": (4, 3)},
    "push": {"Oracle": (100, 0), "EIL": (79, 3), "BC": (66, 4), "RL": (16, 5),
             "TCN": (76, 3), "RIL-Co": (22, 6), "Random": (0, 0)},
    "stir": {"Oracle": (100, 0), "EIL": (83, 3), "BC": (55, 4), "RL": (32, 7),
             "TCN": (61, 4), "RIL-Co": (54, 7), "Random": (0, 0)},
}  # fmt: skip
# paper Table 2: minimum distance (m), mean and std
PAPER_MIN_DISTANCE = {
    "reach": {"Oracle": (0.0175, 0.0105), "EIL": (0.0339, 0.0166), "BC": (0.0374, 0.0174),
              "RL": (0.0716, 0.0224), "TCN": (0.0371, 0.0172), "RIL-Co": (0.0371, 0.0153),
              "Random": (0.2059, 0.0675)},
    "push": {"Oracle": (0.0242, 0.0060), "EIL": (0.0290, 0.0350), "BC": (0.0403, 0.0435),
             "RL": (0.1768, 0.1790), "TCN": (0.0305, 0.0275), "RIL-Co": (0.1011, 0.0484),
             "Random": (0.1456, 0.0152)},
    "stir": {"Oracle": (0.0108, 0.0017), "EIL": (0.0388, 0.0173), "BC": (0.0543, 0.0300),
             "RL": (0.0626, 0.0045), "TCN": (0.0504, 0.0175), "RIL-Co": (0.0723, 0.0410),
             "Random": (1.2184, 0.1304)},
}  # fmt: skip
# paper Table 4 (the real arm, six discrete moves, 20 demos, 20 trials): success (%) of BC
# and EIL, mean and std
PAPER_REAL_SUCCESS = {
    "reach": {"BC": (40, 11), "EIL": (80, 9)},
    "push": {"BC": (10, 7), "EIL": (75, 10)},
}
# paper Table 4: the extraneous share (%) of the real arm's demos, before filtering and after
PAPER_REAL_EXTRANEOUS = {"reach": (34.6, 9.6), "push": (39.4, 4.1)}


def paper_extraneous(task: str, real: bool = False) -> str:
    """The extraneous share of the paper's demos of ``task`` before filtering and after UVA
    on its psi_I,A embeddings, as "28.4 % → 6.8 %": of its sim demos (Table 5), or with
    ``real`` of the real arm's (Table 4, marked so); "-" for a task it does not have."""
    if real:
        shares = PAPER_REAL_EXTRANEOUS.get(task)
        return "-" if shares is None else f"{shares[0]:.1f} % → {shares[1]:.1f} % (Table 4)"
    counts = PAPER_TABLE5.get(task)
    if counts is None:
        return "-"
    before, after = (100 * bad / n for bad, n in (counts["original"], counts["image-action"]))
    return f"{before:.1f} % → {after:.1f} %"


PAPER_ORDER = ("Oracle", "EIL", "BC", "RL", "TCN", "RIL-Co", "Random")


def in_paper_order(names) -> list[str]:
    names = list(dict.fromkeys(names))
    return [n for n in PAPER_ORDER if n in names] + [n for n in names if n not in PAPER_ORDER]


def mean_std(stat: dict | None, scale: float, digits: int) -> str:
    if stat is None:
        return "-"
    return f"{scale * stat['mean']:.{digits}f} ± {scale * stat['std']:.{digits}f}"


def paper_mean_std(pair: tuple[float, float] | None, scale: float, digits: int) -> str:
    if pair is None:
        return "-"
    return f"{scale * pair[0]:.{digits}f} ± {scale * pair[1]:.{digits}f}"
