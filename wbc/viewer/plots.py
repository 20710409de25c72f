def plot_run(*a, **k): raise NotImplementedError
def plot_tracking(*a, **k): raise NotImplementedError
