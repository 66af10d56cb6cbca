"""Other planners run on our VKC problems, for side-by-side benchmarks (optional extras)."""

from uamkit.peer.trajopt import (
    INSTALL_HINT,
    PeerResult,
    PeerUnavailable,
    TrajOptPeer,
    trajopt_available,
)

__all__ = ["INSTALL_HINT", "PeerResult", "PeerUnavailable", "TrajOptPeer", "trajopt_available"]
