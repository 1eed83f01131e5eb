"""Named studies and the scenarios their checks share."""
