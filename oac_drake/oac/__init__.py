"""OAC records and the supervisor that sequences the behaviours."""
