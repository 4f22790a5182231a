# One instance of the perception segmentation.
uint32 instance_id          # id in the instance image, 0 is background
uint8 semantic_class        # index into the 9 semantic classes (see pickeval.schemas.classes)
float32 confidence          # segmentation confidence in [0, 1]
uint32 pixel_count          # pixels of this instance in the instance image
