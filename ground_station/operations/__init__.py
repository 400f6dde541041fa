"""Operations: the CLI, the upload and commands over zenoh, the record, the launcher and mc-demo."""
