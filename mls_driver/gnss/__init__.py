"""GNSS driver core (no rclpy): framing, decoding and stamping of NMEA, NovAtel and u-blox streams.

    from mls_driver.gnss import GnssDecoder, GnssMessageConfig, to_messages
    dec = GnssDecoder()
    for sol in dec.feed(chunk):
        for topic, msg in to_messages(sol, GnssMessageConfig(baseline_body_m=(0, 1, 0))): ...

Modules: framer (mixed-stream framing + counters), nmea / ubx / novatel (per-format decoders),
solutions (the contract's records), decoder (stream -> stamped solutions), messages (records ->
contract messages), serial_reader (pyserial / TCP link that reports a vanished device).
"""
from mls_driver.gnss.decoder import GnssCounters, GnssDecoder, GnssDecoderConfig
from mls_driver.gnss.framer import Frame, FramerCounters, GnssFramer
from mls_driver.gnss.messages import GnssMessageConfig, to_messages
from mls_driver.gnss.solutions import BaselineSolution, HeadingSolution, PositionSolution, SolutionType

__all__ = ["GnssCounters", "GnssDecoder", "GnssDecoderConfig", "Frame", "FramerCounters", "GnssFramer",
           "GnssMessageConfig", "to_messages", "BaselineSolution", "HeadingSolution", "PositionSolution",
           "SolutionType"]
