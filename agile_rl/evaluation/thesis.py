"""The thesis's results (tables 4.1 and 4.3, SPEC section 8), 5000 episodes each.

Rates in percent: {policy: {ranges: (success, crashed, not passed)}}.
"""

THESIS_RESULTS = {
    "random": {"train": (0.00, 100.0, 0.00), "test": (0.00, 100.0, 0.00)},
    "target": {"train": (0.00, 3.38, 96.62), "test": (0.12, 8.20, 91.68)},
    "sparse": {"train": (61.08, 15.04, 23.88), "test": (37.58, 26.04, 36.38)},
    "sync": {"train": (97.52, 1.14, 1.34), "test": (77.30, 10.52, 12.18)},
}
THESIS_EPISODES = 5000
