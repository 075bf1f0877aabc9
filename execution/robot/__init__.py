"""The Fetch's own description (fetch.urdf) and its stored disabled self-collision pairs."""
