"""``modelgen tune``: the search space, candidates as edited model text, the search, its report."""
