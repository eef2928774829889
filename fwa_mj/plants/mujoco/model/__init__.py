"""The MuJoCo plant's model: finding the MJCF file a scenario names (:mod:`.files`), its
load-time checks (:mod:`.check`) and the model-building helpers the plant fits the aircraft
with (:mod:`.build`)."""
