"""What the tests of DisBC's worker modes share: steps of the batched filter and another mode from
the same observations, asserted to give the same numbers."""

import torch


def assert_same_steps(batched, other, objects, links: int, steps: int = 3, seed: int = 0, failed=(), actions: bool = False):
    """Step both ``steps`` times on the same noisy observations (and, with ``actions``, the same
    random per-link actions); the estimates and log-weights must agree. Returns the last pair of
    estimates."""
    g = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        q = 0.3 + 0.05 * torch.randn(links, 2, generator=g)
        act = {"action": 0.05 * torch.randn(links, 2, generator=g)} if actions else {}
        a, b = batched.step(q, objects, failed=failed, **act), other.step(q, objects, failed=failed, **act)
        torch.testing.assert_close(a.state, b.state, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(a.log_weights, b.log_weights, atol=1e-4, rtol=1e-4)
    return a, b


def native_available() -> bool:
    """Whether the install built the native step (``inference.native``)."""
    from inference.native import NativeKernelUnavailable, load_kernel

    try:
        load_kernel()
        return True
    except NativeKernelUnavailable:
        return False
