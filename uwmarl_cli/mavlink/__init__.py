"""MAVLink: the tlog reader and writer and the mission protocol; the only importer of pymavlink."""
