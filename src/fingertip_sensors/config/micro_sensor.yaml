# placeholder, replaced by the driver work
