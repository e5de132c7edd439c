"""Console-server core: settings, database, errors, security, logging, pagination, audit."""
