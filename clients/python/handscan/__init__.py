"""handscan: Python readers for the handscan rig's files (Debian's /usr/bin/python3).

    import handscan
    s = handscan.open_session("DATA/sessions/NAME")   # a recorded session's store
    img = s.frame(s.sets[0].seq, "cam_00")            # numpy; raw records are np.memmap views

    c = handscan.Client("unix:/run/handscan/handscand.sock")  # the daemon (handscan.client)

    a = handscan.open_analysis("OUT")                 # `handscan analyze --out OUT`'s folder
    d = a.deformation                                 # (points, poses) mm, NaN = none; memmap

Needs numpy (python3-numpy); lz4 records need python-lz4 (python3-lz4); the client needs
python3-grpcio, python3-protobuf and the generated stubs (handscan.v1, built into
build/python); the analysis report (python3 -m handscan.analysis_report) needs matplotlib
(python3-matplotlib). See clients/python/README.md.
"""

import pkgutil

# handscan.v1 (the generated gRPC stubs) is not in this folder: the build writes it to
# build/python/handscan/v1 and `make install` to dist-packages/handscan/v1. extend_path joins
# any `handscan/` folder on sys.path to this package, so `import handscan.v1` finds them.
__path__ = pkgutil.extend_path(__path__, __name__)

# Client (handscan.client) is left out of __all__: it needs grpc and the stubs.
__all__ = ["open_session", "Session", "RecordedSet", "RecordRef", "Timestamps", "open_clip",
           "open_analysis", "Analysis"]


def open_session(path, verify=True):
    """Opens a recorded session's store; see handscan.session.open_session. verify=True (the
    default) checks each frame's payload CRC32C; verify=False skips it for speed."""
    from .session import open_session as _open
    return _open(path, verify=verify)


def open_clip(path):
    """Opens a simulated clip (handscan sim generate); see handscan.clip.Clip."""
    from .clip import Clip
    return Clip(path)


def open_analysis(path):
    """Opens a `handscan analyze` output folder; see handscan.analysis.Analysis."""
    from .analysis import open_analysis as _open
    return _open(path)


def __getattr__(name):
    # Lazy, so that `python3 -m handscan.session` does not import the module twice.
    if name in ("Session", "RecordedSet", "RecordRef", "Timestamps"):
        from . import session
        return getattr(session, name)
    if name == "Analysis":
        from .analysis import Analysis
        return Analysis
    if name == "Client":
        from .client import Client
        return Client
    raise AttributeError("module 'handscan' has no attribute '%s'" % name)
