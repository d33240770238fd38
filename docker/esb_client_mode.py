"""Container shim: run esb sessions in the Zenoh mode named by ESB_ZENOH_MODE (e.g. "client").

The router enforces access control only on traffic it forwards, and a zenoh 1.x router does not forward
between peers (peers are expected to reach each other directly, which would bypass it). So in the
containers every service is a client of the router. SessionConfig takes its mode from the code, not the
environment; until esb_common.zenoh_session reads ESB_ZENOH_MODE itself, this module applies it. The
image imports it at interpreter start through a .pth file (not sitecustomize: Debian's own shadows it).
Routers keep their mode.
"""

import os

_MODE = os.environ.get("ESB_ZENOH_MODE")

if _MODE:
    import json

    from esb_common import zenoh_session

    _to_zenoh = zenoh_session.SessionConfig.to_zenoh

    def _to_zenoh_in_mode(self):
        conf = _to_zenoh(self)
        if self.mode != "router":
            conf.insert_json5("mode", json.dumps(_MODE))
        return conf

    zenoh_session.SessionConfig.to_zenoh = _to_zenoh_in_mode
