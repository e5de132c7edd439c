"""Reports, analytics and clinic interoperability (issue 8): versioned movement analysis of
stored telemetry, session and progress reports (JSON, HTML, PDF), telemetry exports, the FHIR
R4B export and clinic webhooks. See docs/reports.md."""
