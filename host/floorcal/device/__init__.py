"""The host side of the robot's serial devices, their simulations, and the board's firmware tools.

The colour sensor board: :mod:`.protocol` (the protocol's table, COBS frames,
CRC-16/CCITT-FALSE, messages, the streaming parser; docs/protocol.md),
:mod:`.protocol_header` (the firmware's protocol header generated from that
table), :mod:`.client` (:class:`~.client.SensorBoard`), :mod:`.clock` (board
time to host time), :mod:`.flash` (build and upload the firmware) and
:mod:`.fuzz` (fuzzing the host's parser). The laser and the base:
:mod:`.hokuyo` (Hokuyo URG-04LX, SCIP 2.0) and :mod:`.p2os` (Pioneer 2-DX,
P2OS). Shared by all: :mod:`.transport` (serial ports, port detection) and
:mod:`.readings` (the stamped readings a driver hands the recorder). The
simulated devices: :mod:`.mock` (the colour board, with fault injection),
:mod:`.hokuyo_mock`, :mod:`.p2os_mock`, :mod:`.wire` (a serial line's timing)
and :mod:`.pty` (a simulated device behind a pseudo-terminal). docs/device.md
and docs/devices.md describe them.
"""
