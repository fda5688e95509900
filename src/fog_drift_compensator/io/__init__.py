"""Bags in and out, one module per seam (no import cycle; ``tests/test_reader.py`` checks).

- ``types``: the array containers (``ImuArrays``, ``ScalarArrays``, ``Vector3Arrays``,
  ``BagContents``) — the contract with the rest of the project.
- ``msgtypes``: the supported message types, their fields and names.
- ``cdr``: CDR layouts, shared by the reader, the writer and the node.
- ``mcap``: MCAP framing (magic, opcodes, records, chunks); ``index``: the MCAP summary.
- ``mcap_source`` / ``rosbags_source``: the two decoding paths; ``bagkind``: which applies.
- ``parts``: decoded batches and their assembly into ``types``.
- ``reader``: the public read API (``read_bag``, ``iter_imu_chunks``, ``list_topics``,
  ``read_metadata``, ``message_count``).
- ``writer``: ``McapWriter``; ``background``: driving it from a thread; ``convert``: CSV
  and BROAD recordings to MCAP.
- ``rawbag``: undecoded payloads for ``fogdc play``; ``reorder``: Imu chunks re-sorted by
  header stamp for ``fogdc replay``.
"""
