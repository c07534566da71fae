"""One router per resource; handlers translate HTTP and the trial manager decides."""
