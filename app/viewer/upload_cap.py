"""Uploads refused by the size the browser declares before it sends any of the file.

viser gathers an uploaded file whole in memory before the app sees it; a scan of a few
gigabytes would fill the server's memory before the scan store's cap
(:attr:`app.service.scans.ScanLimits.max_bytes`) could refuse it. The browser says the
file's size first (its transfer-start message): past the cap, the transfer is dropped
there (the parts that follow are ignored by viser, not kept), the tab's progress toast is
closed, and the user told why.

This reaches into viser (its transfer-start message and the GUI's table of transfers
under way; ``viser<1.2`` is pinned in pyproject).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import viser
from viser import _messages

log = logging.getLogger(__name__)


class UploadCaps:
    """The size caps of a server's upload buttons (at most ``cap`` bytes each).

    Args:
        refused: ``refused(client, filename, size, cap)`` for a refused upload, in a
            thread of its own (``client`` None when its tab has gone).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        refused: Callable[[viser.ClientHandle | None, str, int, int], None],
    ) -> None:
        self.server = server
        self._refused = refused
        self._caps: dict[str, int] = {}
        server.gui._websock_interface.register_handler(
            _messages.FileTransferStartUpload, self._start
        )

    def cap(self, handle: viser.GuiUploadButtonHandle, max_bytes: int) -> None:
        """Refuse uploads through ``handle`` of more than ``max_bytes`` bytes."""
        self._caps[handle._impl.uuid] = int(max_bytes)

    def _start(self, client_id: Any, message: _messages.FileTransferStartUpload) -> None:
        """On viser's event loop, after viser's own handler recorded the transfer."""
        cap = self._caps.get(message.source_component_uuid)
        if cap is None or message.size_bytes <= cap:
            return
        self.server.gui._current_file_upload_states.pop(message.transfer_uuid, None)
        # the tab shows the upload's progress until it is acknowledged whole
        self.server.gui._websock_interface.queue_message(
            _messages.FileTransferPartAck(
                source_component_uuid=message.source_component_uuid,
                transfer_uuid=message.transfer_uuid,
                transferred_bytes=message.size_bytes,
                total_bytes=message.size_bytes,
            )
        )
        client = self.server.get_clients().get(client_id)
        name, size = message.filename, message.size_bytes
        loop = self.server.get_event_loop()
        future = loop.run_in_executor(None, self._refused, client, name, size, cap)
        future.add_done_callback(_log_failure)


def _log_failure(future: Any) -> None:
    if future.exception() is not None:
        log.error("telling of a refused upload failed", exc_info=future.exception())


__all__ = ["UploadCaps"]
