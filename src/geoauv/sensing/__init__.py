"""Sensing: the onboard sensors' models and what is estimated from them, below both the
controllers (:mod:`geoauv.control`) and the ground station (:mod:`geoauv.station`)."""
