"""The live 3D view in the browser (viser): a lab's zenoh keys drawn as they come (:mod:`.live`), or a finished run's
recording replayed with a time slider (:mod:`.replay`), both through one renderer of the Foxglove scene messages
(:mod:`.render`) that :mod:`groundstation.scene` makes. ``fleet view`` is its command."""
