"""The face's brightness search model (seed 003 eq. 18) and the face tracker on the RM-GA."""
