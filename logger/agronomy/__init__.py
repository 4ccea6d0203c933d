"""The agronomists' side: the live pass feed, reindex, maps and their exports."""
