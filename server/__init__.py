"""server: the FastAPI app that hosts the controller, its trial manager and telemetry.

It composes vgc_core (which never imports it): ``create_app(settings)`` builds the app
with a lifespan that starts and stops the trial manager; one router per resource
translates HTTP into calls on the manager, which decides. The 3-D scene (viser) and the
dashboard join here in later issues.
"""
