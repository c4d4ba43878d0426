"""handscan: Python readers for the handscan rig's files (Debian's /usr/bin/python3).

    import handscan
    s = handscan.open_session("DATA/sessions/NAME")   # a recorded session's store
    img = s.frame(s.sets[0].seq, "cam_00")            # numpy; raw records are np.memmap views

Needs numpy (python3-numpy); lz4 records need python-lz4 (python3-lz4). See
clients/python/README.md.
"""

__all__ = ["open_session", "Session", "RecordedSet", "RecordRef", "Timestamps", "open_clip"]


def open_session(path, verify=False):
    """Opens a recorded session's store; see handscan.session.open_session."""
    from .session import open_session as _open
    return _open(path, verify=verify)


def open_clip(path):
    """Opens a simulated clip (handscan sim generate); see handscan.clip.Clip."""
    from .clip import Clip
    return Clip(path)


def __getattr__(name):
    # Lazy, so that `python3 -m handscan.session` does not import the module twice.
    if name in ("Session", "RecordedSet", "RecordRef", "Timestamps"):
        from . import session
        return getattr(session, name)
    raise AttributeError("module 'handscan' has no attribute '%s'" % name)
