def solve_direct_shooting(*a, **k):
    raise NotImplementedError
