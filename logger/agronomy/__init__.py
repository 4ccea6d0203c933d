"""The agronomist's side: passes, maps, exports and the web app."""
