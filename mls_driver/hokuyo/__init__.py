"""Hokuyo UTM-30LX-EW driver cores: scip (SCIP 2.0 codec), client (TCP session), stamping (SCS pairing, /scan)."""
