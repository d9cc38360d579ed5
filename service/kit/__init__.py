"""What the domains share: settings, database, problems, paging, the codec, and the job runner with its pool."""
